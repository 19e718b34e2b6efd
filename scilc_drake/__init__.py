"""scilc-drake: iterative learning control for trials of varying length, on Drake."""

__version__ = "0.1.0"
