//! Behaviour tests of the maze task that span modules.

mod env;
mod layout;
