"""``copy.deepcopy`` of curves and tables whose tensors carry an autograd graph.

A table built with gradients on holds its distances as functions of the curve (their
graph reaches the control points), and a curve made from a network's output holds that
output: torch deep-copies only graph leaves, and raises for the rest. A copy is a snapshot
of the values, as pickle and ``torch.save`` make it: each such tensor is copied detached
(the original keeps its graph), every other tensor and attribute is deep-copied as usual,
and objects shared inside the copied structure stay shared (the copy's table answers for
the copy's curve).
"""

from __future__ import annotations

import copy

import torch
from torch import nn


def deepcopy_detached(obj: nn.Module, memo: dict) -> nn.Module:
    """``copy.deepcopy(obj, memo)`` with every non-leaf tensor ``obj`` reaches (its
    buffers and attributes, those of the modules and dicts among them) copied detached."""
    for tensor in _graph_tensors(obj, set()):
        if id(tensor) not in memo:
            memo[id(tensor)] = tensor.detach().clone()
    cls = type(obj)
    new = cls.__new__(cls)
    memo[id(obj)] = new
    new.__setstate__(copy.deepcopy(obj.__getstate__(), memo))
    return new


def _graph_tensors(value, seen: set):
    """The tensors with an autograd history reachable from ``value`` through modules'
    ``__dict__`` (parameters, buffers, attributes), dicts, lists and tuples."""
    if id(value) in seen:
        return
    seen.add(id(value))
    if isinstance(value, torch.Tensor):
        if value.grad_fn is not None:
            yield value
    elif isinstance(value, nn.Module):
        yield from _graph_tensors(value.__dict__, seen)
    elif isinstance(value, dict):
        for item in value.values():
            yield from _graph_tensors(item, seen)
    elif isinstance(value, (list, tuple)):
        for item in value:
            yield from _graph_tensors(item, seen)
