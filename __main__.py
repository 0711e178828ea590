from amoebot.cli import main

main()
