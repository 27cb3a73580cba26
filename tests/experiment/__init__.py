"""Tests of lsevo/experiment/."""
