//! How many threads the model's arithmetic uses, and in how many pools.
//!
//! candle runs matrix products on rayon's global pool, and elementwise
//! operations on a second pool of its own whose idle workers spin (up to
//! 25,000 rounds) before they sleep, while the main thread waits for them
//! without sleeping at all. Two pools on the same cores made the workers of
//! one spin while the other computed, and two trainings sharing a 2-core
//! machine each took 2.4 to 3.6 times their quiet time (1.0 to 1.8 with one
//! pool; docs/benchmarks.md#threads-on-a-shared-machine). So the model uses one pool: rayon's,
//! sized here, which runs the products and the fused kernels
//! (`model::fused`); candle's own pool is turned off (`CANDLE_NUM_THREADS=1`,
//! unless the user set it), and what elementwise work candle still does
//! runs on the calling thread.

use std::num::NonZeroUsize;

/// Sizes the pools once, before the first tensor operation and before any
/// other thread starts. `threads`: the count, else `RAYON_NUM_THREADS`,
/// else one per core. Returns the count in use.
pub fn configure(threads: Option<NonZeroUsize>) -> Result<usize, String> {
    let from_env = std::env::var("RAYON_NUM_THREADS")
        .ok()
        .and_then(|v| v.parse::<NonZeroUsize>().ok());
    let n = threads
        .or(from_env)
        .or_else(|| std::thread::available_parallelism().ok())
        .map_or(1, NonZeroUsize::get);
    // candle sizes its products from RAYON_NUM_THREADS; keep the two equal.
    // Environment writes are sound here: no other thread runs yet.
    std::env::set_var("RAYON_NUM_THREADS", n.to_string());
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        std::env::set_var("CANDLE_NUM_THREADS", "1");
    }
    match rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
    {
        Ok(()) => Ok(n),
        // Already sized (a second call in one process): keep the first.
        Err(_) if rayon::current_num_threads() == n => Ok(n),
        Err(e) => Err(format!("cannot start {n} threads: {e}")),
    }
}
