"""Tests of lsevo/evolution/."""
