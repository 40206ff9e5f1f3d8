//! Stereo fusion node: axis planes + attitude -> pile measurement
