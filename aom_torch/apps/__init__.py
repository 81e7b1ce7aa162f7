"""Uses of a map (§6.2, appendix A): attribute search, place categorization, change between
mapping runs. Each lives in its own module; nothing is imported here so that the robot runtime
stays light."""
