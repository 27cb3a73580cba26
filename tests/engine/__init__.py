"""Tests of lsevo/engine/."""
