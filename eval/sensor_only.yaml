# One episode on sensor-only perception, to look at: the figures/pipeline.png of its report
# shows what the rgbd translator saw (the noisy sensor's RGB and depth) and the boxes it
# found, the belief it made and the actions nesy took.
#   nesy-maniskill eval --protocol eval/sensor_only.yaml
name: sensor_only
description: >
  One Simple Stack episode on the Panda: nesy on the sensor-only rgbd translator, the
  noisy sensor with domain randomization, three objects (YCB when installed).
tasks: [simple_stack]
robots: [panda]
policies:
  - {name: nesy, config: policies/nesy.yaml}
translator: rgbd
sensor: noisy
domain_randomization: true
object_set: auto
num_objects: 3
trials: 1
seed_base: 1
max_actions: 20
workers: 0  # one episode: a worker process would only add its start-up
