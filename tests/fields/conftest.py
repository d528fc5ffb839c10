"""Shared helpers of the fields tests: the naive references, loaded under a unique name."""

import importlib.util
import pathlib
import sys

_path = pathlib.Path(__file__).with_name("naive.py")
_spec = importlib.util.spec_from_file_location("granflow_fields_naive", _path)
naive = importlib.util.module_from_spec(_spec)
sys.modules["granflow_fields_naive"] = naive
_spec.loader.exec_module(naive)
