"""Tests of lsevo/robots/."""
