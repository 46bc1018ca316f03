//! Grid A* path planning (F = G + H): 8-connected, no corner cutting, octile heuristic.
