"""The confidence levels that name a node's parts, shared by every module that asks "is it there?".

A node's calibrated p-contour (:meth:`hecmap.nodes.Nodes.radius`) holds a fraction p of the
returns it was fitted to. Two levels recur across the library and must agree:

* the *core*, :data:`CORE_P`: the contour holding half a node's returns, its body rather than
  its tail. A beam that passes through a core saw through the node (change detection's removed
  nodes, explored space's grazing walls);
* the *extent*, :data:`EXTENT_P`: the contour holding nearly all of them. A point outside every
  node's extent is one the map cannot explain (change detection's novelty, ``update``'s far
  points that get nodes of their own, explored space's test that a return is not a node's own).

This module imports nothing, so the upload parser's child process can use it under its memory cap.
"""

__all__ = ["CORE_P", "EXTENT_P"]

#: A node's core: the contour holding half its returns.
CORE_P = 0.5
#: A node's whole extent: the contour holding all but 1 % of its returns.
EXTENT_P = 0.99
