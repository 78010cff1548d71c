# A live session with no hardware: the simulated worker as both skeleton streams, played in real
# time, recorded to MCAP, shared on LSL (this machine only) and on a Foxglove server.
#
#   python -m pip install -e ".[mcap,lsl,foxglove]"
#   hdtfusion live --config examples/live_session.yaml
#   python examples/lsl_consumer.py          # in a second terminal: the aligned skeleton over LSL
#
# For the lab: replace the sim source with an xsens_udp source (the MVN network stream) and an
# mcap_replay or lsl_skeleton source (the markerless tracker), add polar_h10 and plux sources, and
# drop `scope: machine` so that other machines see the LSL streams.
session:
  duration: 120
  output: live-session.mcap
  status: true
  lsl: {prefix: hdtfusion, scope: machine, session_id: hdtfusion-example}
  foxglove: {host: 127.0.0.1, port: 8765}
aligner: lab_default
sources:
  - {kind: sim, speed: 1.0, duration_s: 600}
