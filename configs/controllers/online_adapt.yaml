# `coiler run --adapt online` (coiler.online_adapt.OnlineAdaptConfig): update jobs of the pignn / no_physics predictor
# from the trial's own perceived transitions (+ the physics residual for pignn) in a worker process (or thread).
first_tick: 10      # earliest first job start (1 s at 10 Hz); it waits for min_windows + holdout windows (tick 18)
every_ticks: 25     # a job starts every 2.5 s ...
lag_ticks: 25       # ... and its weights are swapped in 25 ticks after its start (joined there; one job at a time)
steps: 5            # gradient steps per job: fixed work, so a seed fixes the trial
batch: 16           # windows per step
lr: 1.0e-3          # Adam (on the decoder only: a fresh Adam moves every parameter by ~lr per step)
holdout: 6          # newest one-step windows held out: a job that fits them worse (or gives NaN) is rejected
min_windows: 8      # training windows a job needs to start
window_ticks: 400   # newest ticks a job learns from
reject_margin: 0.0
trainable: [decoder.]   # parameter name prefixes a job updates: the decoder (last MLP) only; all of them
                        # generalised worse to other trajectories in a first look (synthetic and rig transitions)
physics: null       # null: as the model's variant (pignn: data + physics residual; no_physics: data only)
executor: thread    # thread: a worker thread of the loop's process; process: one worker process per trial ("spawn",
                    # off the loop's GIL). Same trial either way. Measured 2026-12-17 (2 cores, load 5, 3 seeds, realtime,
                    # examples/compare_adapt_executors.py): pooled tick compute p99 thread 41-42 ms, process 55 ms (nice 0)
                    # / 48 ms (nice 5): the worker process takes a whole core from the loop where the thread is paced
                    # by the GIL, so the thread stays the default
worker_nice: 0      # niceness added to the worker process; 10 starved it on the loaded 2-core machine (jobs 1.6-3.8 s,
                    # lockstep joins waited up to 2.5 s)
