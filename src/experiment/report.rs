//! Plots (plotters, PNG and SVG) and the markdown report of an experiment.
//!
//! OWNED BY HELPER H3.
