"""The search (section IV-A): random orientations, GENERATE_SUBGOAL, the strategies, shortcutting
and the pre-search check of the model."""
