"""Tests of lsevo/store/."""
