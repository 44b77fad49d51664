//! End-to-end tests: one test binary, one module per area.

mod aspects;
mod collision;
mod common;
mod dynamics;
mod experiment;
mod ik;
mod ocp;
mod plot;
mod robot;
mod scan;
