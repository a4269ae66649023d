//! RRTˣ replanner (work in progress).
