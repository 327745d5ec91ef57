"""``python -m latentpi_lite.tasks.fetchpush``: measure the scripted expert (:mod:`.measure`)."""

from latentpi_lite.tasks.fetchpush.measure import main

if __name__ == "__main__":
    main()
