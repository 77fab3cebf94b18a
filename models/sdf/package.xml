<?xml version="1.0"?>
<package format="2">
  <name>drake_tactile</name>
  <version>0.1.0</version>
  <description>Models of drake_tactile: an LWR-III-like arm, a five-pad tactile gripper, a ball and a dumbbell.</description>
  <maintainer email="maintainers@users.noreply.example">drake_tactile maintainers</maintainer>
  <license>BSD-3-Clause</license>
</package>
