import os

os.environ.setdefault("MENAGERIE_ROOT", "/work/shared/menagerie")
