# Example deployment: two robots (spot1, spot2) and a base station on one mesh.
# One block per node, addressed by its full name (namespace/node), so every robot is started
# with this same file:  --params-file config/example_deployment.yaml -r __ns:=/spot1
# Package READMEs list every parameter with its range.
/spot1/data_reporter:
  ros__parameters:
    robot_id: spot1
/spot2/data_reporter:
  ros__parameters:
    robot_id: spot2
/base/data_reporter:
  ros__parameters:
    robot_id: base
