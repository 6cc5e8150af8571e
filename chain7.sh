export PYTHONPATH=/work/wt-ga
PY=/work/main/.venv/bin/python
cd /work/wt-ga
OLD="--set planner.swarm.search.w_split=0 --set planner.swarm.search.w_stretch=0 --set planner.swarm.rejoin=false --set planner.swarm.search.split_bridged=false --set planner.swarm.uav_keep_s=600"
T="$PY benchmarks/swarm_tune.py --out t22.csv --steps 22000"
for pl in static relay; do $T --seeds 1-3 --scenario random_walk --link 50 --tag old --planner $pl; done
$T --seeds 1-3 --scenario random_walk --link 50 --tag new
$T --seeds 1-3 --scenario random_walk --link 50 --tag old $OLD
$T --seeds 1-6 --scenario boids --link 50 --tag new
for pl in static relay; do $T --seeds 1-6 --scenario boids --link 30 --tag old --planner $pl; done
for pl in static relay; do $T --seeds 1-3 --scenario boids --link 100 --tag old --planner $pl; done
$T --seeds 1-3 --scenario boids --link 100 --tag new
$T --seeds 1-3 --scenario boids --link 100 --tag old $OLD
$T --seeds 3,4,5 --scenario boids --link 30 --tag new
