"""Task allocation by particle swarm over a real-coded vector (paper 3.2).

Modules: allocation.
"""
