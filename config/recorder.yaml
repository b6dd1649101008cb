# Parameters of uvms_bringup/recorder_node (installed to share/uvms_bringup/config/).
#   ros2 run uvms_bringup recorder_node --ros-args --params-file config/recorder.yaml \
#       -p output_dir:=runs/my_run -p metadata.scenario:=paper_square
# Every parameter is read-only (set at start): the bag is opened once.
recorder_node:
  ros__parameters:
    use_sim_time: true  # time comes from /clock (uvms_sim/sim_node); stamps of messages
                        # without a header (markers) are this clock at reception
    autostart: true     # configure and activate at start (false: wait for `ros2 lifecycle set`)
    output_dir: ''      # bag directory to create (must not exist); '' -> runs/record_<UTC time>
    topics: ['']        # [''] = every contract topic (uvms_msgs_py.names.TOPICS)
    flush_period_s: 1.0  # s (wall clock): chunk close + flush; the most a SIGKILL can lose
    history_depth: 10000  # messages per subscription kept by the middleware while a callback lags
    control_period_s: 0.0  # s; 0 = infer the control grid from the stamps (median step)
    clock_reliable: false  # true: /clock reliable (every tick of uvms sim_node's reliable
                           # /clock; uvms run sets it); false: best effort, matches any
    metadata:           # stored in the bag's custom_data (metadata.yaml)
      scenario: ''
      method: ''
      seed: ''
      git_revision: ''  # '' -> `git describe --always --dirty` of the working directory
      events: ''        # scenario timeline as JSON: [{"at": 6.0, "inject_fault": "thruster_1"}]
