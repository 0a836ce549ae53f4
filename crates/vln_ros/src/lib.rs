//! ROS 1 glue for vln-ros nodes: node handle, parameters, message conversions, clocks.
