"""The `jaxss` command line (`main`) and the main job of the quick start (`run_demo`)."""

from jaxss.cli._demo import PAPER_STUDY, run_demo
from jaxss.cli._main import build_parser, main

__all__ = ["PAPER_STUDY", "build_parser", "main", "run_demo"]
