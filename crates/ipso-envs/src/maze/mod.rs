//! The 2-D maze task: layouts, point-agent dynamics s' = s + a, walls, run-time obstacles.
