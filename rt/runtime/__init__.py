"""The real-time machinery a session runs on: clocks (``clock``), the fixed-rate loop
(``loop``), the deadline monitor and its degrade policy (``deadline``), the preallocated
frame ring (``frame_ring``), the camera grabber and detector worker threads (``workers``),
the hand thread behind a newest-command mailbox (``hand_io``), jitter hygiene
(``jitter``), preallocation (``prealloc``), cold-start warm-up children (``warmup``),
the bounded event log (``events``), the streamed trial log (``trial_log``), the start-up
self-test (``selftest``), systemd integration (``service``), host facts (``host``) and
JSON output (``jsonout``). Nothing here imports a rig or a session."""
