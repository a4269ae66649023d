//! Q-learning tracker and Mellinger conversion (work in progress).
