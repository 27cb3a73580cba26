"""Tests of lsevo/analysis/."""
