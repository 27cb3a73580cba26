"""Tests of lsevo/sim/."""
