"""What the fcu and the sim share, and nothing else: frames and state types (frames), the
lockstep codec (codec), per-period CSV logs (csvlog), endpoint URLs and the lines a process
announces (urls), and the Zenoh keys and payload schemas (monitoring). Neither fcu/ nor sim/
imports the other; both import this."""
