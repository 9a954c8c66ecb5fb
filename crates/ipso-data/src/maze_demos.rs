//! Maze demonstrations: smooth, varied, wall-free expert paths between random free cells.
