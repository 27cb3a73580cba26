"""Tests of lsevo/interop/."""
