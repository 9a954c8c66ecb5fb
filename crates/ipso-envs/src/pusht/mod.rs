//! PushT: a port of the pymunk reference environment onto rapier2d.
