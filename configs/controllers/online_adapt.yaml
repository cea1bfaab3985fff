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
executor: process   # process: one worker process per trial ("spawn", torch one thread; off the loop's GIL); thread: a
                    # worker thread of the loop's process (measured: it raised tick compute p99 from 60-77 to 90-152 ms)
worker_nice: 10     # the worker process's niceness (the ticks get the CPU first on a busy machine)
