"""The Studio tab's machinery: its fair job scheduler and process, flown tests, tables and charts (the panel itself is panels/studio.py)."""
