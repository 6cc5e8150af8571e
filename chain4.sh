export PYTHONPATH=/work/wt-ga
PY=/work/main/.venv/bin/python
cd /work/wt-ga
for pl in static relay; do $PY benchmarks/swarm_tune.py --out t22.csv --seeds 1-6 --steps 22000 --scenario boids --link 50 --tag old --planner $pl; done
$PY benchmarks/swarm_tune.py --out t22.csv --seeds 1-4 --steps 22000 --scenario boids --link 50 --tag old
