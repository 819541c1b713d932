//! vlamotor: test, select, repair and export for Vision-Language-Action robot policies.
pub mod select;
