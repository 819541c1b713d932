//! Small, dependency-free SVG plots for the report.
