//! Node runtime: pipeline config, iceoryx2 services from one factory, clocks, traces
