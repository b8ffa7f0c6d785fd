from matc.cli import main

if __name__ == "__main__":      # imported (a worker's start, a tool), it runs nothing
    main()
