"""What a run leaves behind: metrics and summaries, the run trace, the run folder and its atomic writes,
the rerun recording and the static figures. Reads the loop's results; never drives the loop."""
