#!/usr/bin/env bash
# `make demo`: runs the demo experiment (experiments/demo.launch.yaml) on the simulated arena, then says
# where its outputs are.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC1091
. ./env.sh
# Calibrate the simulated camera first, as in the lab: the detector maps pixels to the arena with it.
export POULBOT_CALIBRATION="$PWD/runs/calibration/group_test.yaml"
poulbot calibrate --simulate poulbot_sim/config/scenarios/group_test.yaml -o "$POULBOT_CALIBRATION" | tail -n 2
before=$(ls -1d runs/*_demo* 2>/dev/null | sort | tail -n 1 || true)
# A bag of the run, started before the nodes so that it has their first messages: what the tracker took and gave
# (its configuration too, for `poulbot track BAG`), the robot, the behaviour's events and the simulator's truth.
# No camera images in the bag (a 40 s run would be ~1 GB); POULBOT_DEMO_TOPICS adds topics. POULBOT_DEMO_VIDEO=1
# also records the camera as an MJPG video with its timestamps (RUN/camera.avi), for `poulbot review RUN`.
bag_tmp="runs/.demo_$$/bag"
rm -rf "runs/.demo_$$"
mkdir -p "runs/.demo_$$"
# shellcheck disable=SC2086
poulbot bag record -o "$bag_tmp" --status-interval 0 vision/foreground vision/robots tracking/chicks \
  tracking/group tracking/config experiment/events sim/ground_truth ${POULBOT_DEMO_TOPICS:-} \
  >"runs/.demo_$$/record.log" 2>&1 &
recorder=$!
video_recorder=""
if [ "${POULBOT_DEMO_VIDEO:-0}" = "1" ]; then
  poulbot run poulbot_vision video_recorder --ros-args -p use_sim_time:=true -p codec:=MJPG \
    -p record_path:="$PWD/runs/.demo_$$/camera.avi" >"runs/.demo_$$/video.log" 2>&1 &
  video_recorder=$!
fi
stop_recorder() {
  for pid in "$recorder" $video_recorder; do kill -INT "$pid" 2>/dev/null || true; done
  for pid in "$recorder" $video_recorder; do wait "$pid" 2>/dev/null || true; done
}
trap stop_recorder EXIT
status=0
poulbot launch experiments/demo.launch.yaml "$@" || status=$?
stop_recorder
trap - EXIT
run_dir=$(ls -1d runs/*_demo* 2>/dev/null | sort | tail -n 1 || true)
if [ -z "$run_dir" ] || [ "$run_dir" = "$before" ]; then
  echo "demo: no run folder was made (launch exit status $status)" >&2; exit 1
fi
cp "$POULBOT_CALIBRATION" "$run_dir/calibration.yaml"
if [ -d "$bag_tmp" ]; then
  mv "$bag_tmp" "$run_dir/bag"
  mv "runs/.demo_$$/record.log" "$run_dir/logs/record.log"
  for file in camera.avi camera.timestamps.csv; do
    if [ -f "runs/.demo_$$/$file" ]; then mv "runs/.demo_$$/$file" "$run_dir/$file"; fi
  done
  if [ -f "runs/.demo_$$/video.log" ]; then mv "runs/.demo_$$/video.log" "$run_dir/logs/video_recorder.log"; fi
  rmdir "runs/.demo_$$" 2>/dev/null || true
else
  echo "demo: the recorder wrote no bag (see runs/.demo_$$/record.log)" >&2; status=1
fi
python - "$run_dir" <<'PY'
import csv, math, sys
from pathlib import Path
run = Path(sys.argv[1])
rows = list(csv.DictReader(open(run / "group.csv")))
print(f"\ndemo outputs in {run}/")
for item in sorted(run.rglob("*")):
    if item.is_file():
        print(f"  {item.relative_to(run)}  ({item.stat().st_size} bytes)")
if not rows:
    sys.exit("demo: group.csv has no rows: the graph did not run end to end (see logs/)")
distances = [float(r["robot_group_distance_m"]) for r in rows if not math.isnan(float(r["robot_group_distance_m"]))]
print(f"group.csv: {len(rows)} frames, {rows[-1]['count']} chicks, last dispersion "
      f"{float(rows[-1]['dispersion_m']):.3f} m, mean robot-group distance "
      f"{sum(distances) / max(len(distances), 1):.3f} m")

# The behaviour's record (its log carries every experiment event): trials done, behaviour changes, reactions.
import collections, re
events = [line.split("]: ", 1)[1].split(": ", 1)[1] for line in (run / "logs" / "behavior.log").read_text().splitlines()
          if "]: " in line and ": " in line.split("]: ", 1)[1]]
done = [e for e in events if re.match(r"trial \d+ done", e)]
changes = [e for e in events if re.match(r"\S+ -> \S+ \(", e)]
entered = collections.Counter(c.split(" -> ")[1].split(" ")[0] for c in changes)
stops = collections.Counter(e.split(": ", 1)[1] for e in events if e.startswith("safety stop: "))
lines = ["", "behaviour (leadership test):",
         f"  trials done: {len(done)}" + "".join(f"\n    {d}" for d in done),
         f"  behaviour changes: {len(changes)} (" + ", ".join(f"{k} x{v}" for k, v in sorted(entered.items())) + ")",
         f"  thresholds crossed: {sum(e.startswith('threshold crossed') for e in events)}",
         f"  safety stops: " + (", ".join(f"{k} x{v}" for k, v in sorted(stops.items())) or "none"),
         "  last events:"] + [f"    {e}" for e in events[-8:]]
# Leadership (paper, Fig. 8): robot and group centre on the A-B diagonal, their correlation and the group's lag.
import numpy as np
from poulbot.analysis.leadership import leadership_from_series, plot_diagonal
trace = list(csv.DictReader(open(run / "behavior_trace.csv")))
if trace:
    times = np.array([float(r["time_s"]) for r in trace])
    robot = np.array([(float(r["robot_x_m"]), float(r["robot_y_m"])) for r in trace])
    group = np.array([(float(r["group_x_m"]), float(r["group_y_m"])) for r in trace])
    result = leadership_from_series(times, robot, group)
    plot_diagonal(result, run / "diagonal.png", title="make demo: leadership test")
    lines += [f"  robot and group centre on the A-B diagonal ({times[-1] - times[0]:.0f} s): correlation "
              f"{result.correlation:.2f}; the group follows {result.lag_s:.1f} s behind (velocity correlation "
              f"{result.lag_correlation:.2f} at that lag); plot: diagonal.png"]
with open(run / "summary.txt", "a") as summary:
    summary.write("\n".join(lines) + "\n")
print("\n".join(lines))
if not changes:
    sys.exit("demo: the behaviour node reported no behaviour (see logs/behavior.log)")
PY
if [ -d "$run_dir/bag" ]; then
  echo
  # The recording read back: the analysis report (Fig. 8 for the demo's trials), and a re-tracking of the bag
  # with the live tracker's recorded configuration, its ids compared with the live ones.
  poulbot analyze "$run_dir" -o "$run_dir/report" --quiet | tail -n 3 || status=$?
  poulbot track "$run_dir" --recorded-corrections -o "$run_dir/retracked_tracks.csv" || status=$?
  echo "report: $run_dir/report/index.html"
  if [ -f "$run_dir/camera.avi" ]; then echo "review: poulbot review $run_dir"; fi
fi
exit $status
