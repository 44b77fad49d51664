//! Algorithm 1 (PtP over all candidate pairs) and Problem 2 (assembly-mode change) (being written).
