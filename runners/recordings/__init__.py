"""plateflow.runners.recordings: what a run writes and what it replays, one module per format.

    signallog         `plateflow run --log`: the run loop's observer and the writer process it feeds
    writer            that process (`python -m plateflow.runners.recordings.writer`): CSV or MCAP
    csvfile           CSV: the log's columns, and a replay file read into the graph's inputs
    mcapfile          MCAP: a file read record by record (a cut-off one too), and a plateflow log read back
    bagreplay         rosbag2 (sqlite3 or MCAP storage): a ROS 2 recording replayed into the graph's inputs
    readback          a log of either format read back and plotted
    rostopics         the ROS 2 topic conventions: which signal goes on which topic as which message
    scene             the rig in 3D: /tf frames and the Foxglove scene's shapes
    foxglove_msgs     Foxglove's scene schemas as ROS 2 messages
    foxglove_layout   the Foxglove layout of a ball-on-plate run
    live_view         a run shown while it runs: the Foxglove WebSocket server
"""
