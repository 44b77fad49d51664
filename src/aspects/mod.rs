//! Aspect maps: grid and roadmap samplers, components, connectivity queries (being written).
