//! PNG figures with an embedded font (no system fontconfig) (being written).
