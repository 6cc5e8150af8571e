export PYTHONPATH=/work/wt-ga
PY=/work/main/.venv/bin/python
cd /work/wt-ga
C="--set planner.swarm.search.w_split=2 --set planner.swarm.search.w_stretch=0.02 --set planner.swarm.rejoin=true --set planner.swarm.search.split_bridged=true --set planner.swarm.uav_keep_s=3000"
$PY benchmarks/swarm_tune.py --out t22.csv --seeds 1,2,6 --steps 22000 --scenario boids --link 30 --tag C $C
$PY benchmarks/swarm_tune.py --out t22.csv --seeds 9 --steps 22000 --scenario boids --link 50 --tag C $C
