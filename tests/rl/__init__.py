"""Tests of lsevo/rl/."""
