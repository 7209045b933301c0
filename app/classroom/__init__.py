"""The class: the instructor's desk and tools, the class overview and its CSV, the lesson catalogue, students' display names."""
