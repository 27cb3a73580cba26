"""Tests of lsevo/runtime/."""
