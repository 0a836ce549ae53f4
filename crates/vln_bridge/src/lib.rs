//! Driver bridge core: discrete actions executed as velocity commands closed on odometry.
